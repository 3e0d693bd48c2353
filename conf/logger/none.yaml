# No logger: metrics still land in the run directory's JSON/CSV outputs.
{}
