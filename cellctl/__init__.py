"""cellctl: controller daemon of an event-camera guided robotic drilling cell."""
__version__ = "0.1.0"
