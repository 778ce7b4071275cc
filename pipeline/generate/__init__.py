"""Depth-conditioned image generation: a built-in offline generator and a ControlNet backend for local weights."""
