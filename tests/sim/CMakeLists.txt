# Tests for sim (owned by its implementer).
