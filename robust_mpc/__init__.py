"""robust-mpc"""
from ._version import __version__
