from site_fixtures import browser, built_site  # noqa: F401  (the fixtures of tests/site)
