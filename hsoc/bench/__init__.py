"""The benchmarks and experiments behind ``hsoc bench``: measured figures and the paper's tables,
apart from the runtime (nothing the servers, clients or the dashboard run imports them)."""
