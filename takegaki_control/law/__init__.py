"""The control laws of the thesis: the servo, its configuration, integral action, adaptation."""
