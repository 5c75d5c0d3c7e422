"""Offline gain certificates: (3-40), the region of §3.5, (4-13), (4-20) and their report."""
