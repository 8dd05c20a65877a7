"""Use-cases of the service, free of any web framework: the routers and the workers call these."""
