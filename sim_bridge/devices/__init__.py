"""Per-joint devices of the experimental arm: amplifier, friction, backlash, potentiometer."""
