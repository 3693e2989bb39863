# Tests for integration (owned by its implementer).
