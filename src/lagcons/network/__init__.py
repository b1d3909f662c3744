"""The communication network: directed graphs, switching topologies, connectivity, delays."""
