"""Evaluation against ground truth: segments, maps, place recognition and natural-language goals."""
