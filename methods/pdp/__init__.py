"""PDP baseline re-implementation (planned; not built yet)."""
