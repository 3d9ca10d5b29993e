"""Semantics: objects and room types per place, and natural-language goals scored against them."""
