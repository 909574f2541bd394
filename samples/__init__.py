"""Small shipped data: the built-in sample recording."""
