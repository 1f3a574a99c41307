"""The ident version, from the installed package metadata."""

from importlib import metadata

try:
    __version__ = metadata.version("ident")
except metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
