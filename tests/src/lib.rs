//! vril-tests holds the end-to-end tests that cross crates (in `tests/`): a demonstration
//! recorded, rendered, trained on and replayed as a user would run it. Helpers shared by
//! those tests live here.
