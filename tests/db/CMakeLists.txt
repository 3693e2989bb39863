# Tests for db (owned by its implementer).
