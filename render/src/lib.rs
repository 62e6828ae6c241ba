//! vril-render owns every pixel vril makes: it tessellates a `vril_sim` scene snapshot
//! (plain data: shapes, poses, colours, camera) and draws it with wgpu into the robot's
//! RGB-D head camera (colour and metric depth), builds the gap-filled point cloud the
//! operator sees from a free virtual camera, and draws overlays (target markers, intent
//! arrow, target-gripper ghost, text HUD) for the desktop view, the two eyes of a headset
//! and offscreen tests. It never touches physics. (Content arrives with the renderer issue.)
