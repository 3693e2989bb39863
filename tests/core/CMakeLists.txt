# Tests for core (owned by its implementer).
