"""Navigation controllers: sensor fields, innate OA/TS modules, coordination, baselines."""
