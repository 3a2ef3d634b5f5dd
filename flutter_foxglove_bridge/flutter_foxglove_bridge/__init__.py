"""Live view of flutter-str in Foxglove: a WebSocket bridge for the node graph."""
