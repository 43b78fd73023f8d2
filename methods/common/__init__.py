"""Pieces shared by several transfer methods (one implementation each, reused)."""
