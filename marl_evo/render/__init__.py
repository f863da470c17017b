"""Drawing maps and episodes (matplotlib is imported lazily, inside the functions)."""
