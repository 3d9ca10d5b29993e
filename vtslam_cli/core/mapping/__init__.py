"""Mapping: segments from λ2, the topological map, loop closures, the pose graph, fusion of recordings and routes."""
