"""Sensing: energies from microphone audio (eq. 8) with the paper's framing."""
