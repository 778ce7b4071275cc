"""Learning from demonstrations (docs/conventions.md §13): the oracle's recorded episodes, a behaviour-cloned
point-cloud policy (the ManiSkill challenge's baseline kind) and its closed-loop episodes."""
