"""Recording of study sessions: the data format (schema) and its writers."""
