"""hradviz: see how an importance-driven radiosity solution refines."""
