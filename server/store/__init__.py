"""Persistence: SQLAlchemy models, the engine, and the transactional operations on them."""
