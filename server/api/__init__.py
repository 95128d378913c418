"""The FastAPI application: participant, experimenter and realtime routes."""
