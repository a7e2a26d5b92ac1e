"""The package version, in a module of its own so that implementation modules
(and ``curvskel --version``) read it without importing the package facade."""

__version__ = "0.2.0"
