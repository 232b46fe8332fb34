"""flagenv: Gymnasium environments for a micro-swimmer steered by switching its mastigonemes."""
__version__ = "0.1.0"
