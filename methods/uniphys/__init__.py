"""UniPhys baseline re-implementation (planned; not built yet)."""
