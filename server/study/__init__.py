"""Study design, counterbalancing, the online trial engine and scoring."""
