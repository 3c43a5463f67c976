"""Shared building blocks of tbsnav: keys, codec, bus, scene, geometry, labels and the TBS language."""
