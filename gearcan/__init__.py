"""gearcan: on-line actual engaged gear identification from CAN traffic (Balluchi et al., IFAC 2005)."""

__version__ = "0.1.0"
