-- A model attached to a scenario for live use during recording (one per scenario and kind).
CREATE TABLE scenario_models (
    scenario_id  INTEGER NOT NULL REFERENCES scenarios(id) ON DELETE CASCADE,
    kind         TEXT NOT NULL,                -- "trajectory", ...
    model_id     INTEGER NOT NULL REFERENCES models(id) ON DELETE CASCADE,
    attached_ns  INTEGER NOT NULL,
    PRIMARY KEY (scenario_id, kind)
) STRICT;
