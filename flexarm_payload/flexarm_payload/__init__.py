"""flexarm_payload package."""
