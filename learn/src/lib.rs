//! vril-learn owns what is learned and what it is learned from: demonstration episodes on
//! disk (crash-safe MCAP files with Foxglove-schema protobuf messages), datasets built from
//! them, the visuomotor policy network (CNN, spatial soft-argmax, auxiliary heads), its
//! losses and its training loop (burn). It knows nothing of windows or physics stepping.
//! (Content arrives with the episodes and policy issues.)
