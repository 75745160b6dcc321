"""Acoustic models: source signals, directivity, rooms and propagation."""
