"""The live gateway: Pipeline (decode -> hold -> step -> encode), the daemon loop, sd_notify, signals, reload,
reconnect, the frame player and the perf benchmark. Entry points: ``build.build_gateway``, ``daemon.Daemon``."""
