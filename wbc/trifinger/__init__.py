"""The TriFinger manipulation system."""
