"""Thin routers: parse, call the access policy and a service, shape the answer."""
