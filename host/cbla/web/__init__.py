"""`cbla web`: the live web view of the sculpture (server.py, state.py, static/)."""
