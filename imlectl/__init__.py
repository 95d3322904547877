"""imlectl: real-time generative model predictive control with Implicit Maximum Likelihood Estimation."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("imlectl")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"
