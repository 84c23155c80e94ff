"""CLoSD baseline re-implementation (see shared/DESIGN.md section 5)."""
