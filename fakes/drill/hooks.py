"""The drill and mandrel fakes' hook channel: moved to :mod:`fakes.hooks` (shared with the camera fake);
re-exported here so existing imports keep working."""

from fakes.hooks import HookClient, HookServer

__all__ = ["HookServer", "HookClient"]
