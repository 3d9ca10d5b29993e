"""Appearance: image-descriptor configuration, pooling, and the training of descriptor models."""
