// Tests of Feed: priorities, coalescing, merged diffs, chunked snapshots and resyncs.
#include "firmware/web/feed.h"

#include <gtest/gtest.h>

#include <cstring>
#include <map>

namespace fathom::web {
namespace {

MapPointUpdate Point(uint32_t id, float x) {
  MapPointUpdate p;
  p.id = id;
  p.xyz = {x, 0, 1};
  p.gsd_class = GsdClass::kInRange;
  return p;
}

// Decodes map-point frames into a client-side map, as the viewer does.
struct ClientMap {
  std::map<uint32_t, float> x;
  int frames = 0;
  bool in_sync = false;
  void Apply(const std::vector<uint8_t>& frame) {
    BinaryHeader h;
    std::string error;
    ASSERT_TRUE(ParseBinaryHeader(frame, &h, &error)) << error;
    ASSERT_EQ(h.kind, BinaryKind::kMapPoints);
    ++frames;
    if (h.flags & kFlagReset) x.clear();
    in_sync = (h.flags & kFlagInSync) != 0;
    for (uint32_t i = 0; i < h.count; ++i) {
      const uint8_t* r = frame.data() + kBinaryHeaderBytes + i * kMapPointRecordBytes;
      uint32_t id = r[0] | (r[1] << 8) | (r[2] << 16) | (static_cast<uint32_t>(r[3]) << 24);
      float v;
      std::memcpy(&v, r + 4, 4);
      if (r[16] == kRemovedClass) {
        x.erase(id);
      } else {
        x[id] = v;
      }
    }
  }
};

// Drains everything pending for `client`, applying map frames to `map`; returns the kinds.
std::vector<OutKind> Drain(Feed* feed, int client, ClientMap* map, std::size_t max_bytes = 0) {
  std::vector<OutKind> kinds;
  std::vector<uint8_t> buffer;
  Outgoing out;
  while (feed->Next(client, &out, &buffer)) {
    kinds.push_back(out.kind);
    if (max_bytes > 0) {
      EXPECT_LE(out.Bytes(), max_bytes);
    }
    if (out.kind == OutKind::kMapPoints && map != nullptr) map->Apply(*out.chunk);
    feed->Sent(client, out);
  }
  return kinds;
}

TEST(FeedTest, NewClientGetsEverythingInPriorityOrder) {
  Feed feed;
  feed.SetStatus(R"({"type":"status"})");
  const uint8_t jpeg[] = {0xFF, 0xD8, 0xFF, 0xD9};
  feed.SetThumbnail(jpeg, 1.0);
  MapDiff diff;
  diff.points = {Point(1, 1), Point(2, 2)};
  diff.keyframes = {{5, Rigid3d::Identity()}};
  feed.ApplyMapDiff(diff);
  feed.AddSavedPose(SavedPose{});
  const int c = feed.AddClient("test");
  feed.QueueReply(c, R"({"type":"hello"})");
  ClientMap map;
  const auto kinds = Drain(&feed, c, &map);
  const std::vector<OutKind> expected = {OutKind::kReply,      OutKind::kStatus,
                                         OutKind::kSavedPoses, OutKind::kThumbnail,
                                         OutKind::kKeyframes,  OutKind::kMapPoints};
  EXPECT_EQ(kinds, expected);
  EXPECT_EQ(map.x.size(), 2u);
  EXPECT_TRUE(map.in_sync);
  EXPECT_FALSE(feed.HasPending(c));
}

TEST(FeedTest, StatusAndThumbnailCoalesceLatestWins) {
  Feed feed;
  const int c = feed.AddClient("slow");
  ClientMap map;
  Drain(&feed, c, &map);  // the empty snapshots
  const uint8_t jpeg[] = {1, 2, 3};
  for (int i = 0; i < 1000; ++i) {
    feed.SetStatus("{\"seq\":" + std::to_string(i) + "}");
    feed.SetThumbnail(jpeg, i);
  }
  std::vector<uint8_t> buffer;
  Outgoing out;
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  EXPECT_EQ(out.kind, OutKind::kStatus);
  EXPECT_EQ(*out.shared, "{\"seq\":999}");
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  EXPECT_EQ(out.kind, OutKind::kThumbnail);
  EXPECT_FALSE(feed.Next(c, &out, &buffer));
  const auto stats = feed.Stats();
  ASSERT_EQ(stats.size(), 1u);
  EXPECT_EQ(stats[0].status_coalesced, 999u);
  EXPECT_EQ(stats[0].thumbnails_coalesced, 999u);
}

TEST(FeedTest, StatusOvertakesAPendingMapBacklog) {
  Feed feed;
  MapDiff diff;
  for (uint32_t i = 0; i < 10000; ++i) diff.points.push_back(Point(i, 0));
  feed.ApplyMapDiff(diff);
  const int c = feed.AddClient("weak link");
  std::vector<uint8_t> buffer;
  Outgoing out;
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  EXPECT_EQ(out.kind, OutKind::kSavedPoses);  // empty reset frames come first
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  EXPECT_EQ(out.kind, OutKind::kKeyframes);
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  EXPECT_EQ(out.kind, OutKind::kMapPoints);
  // A status published mid-snapshot goes out before the next map chunk.
  feed.SetStatus("{}");
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  EXPECT_EQ(out.kind, OutKind::kStatus);
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  EXPECT_EQ(out.kind, OutKind::kMapPoints);
}

TEST(FeedTest, LargeMapGoesOutInChunksAndArrivesWhole) {
  FeedLimits limits;
  limits.map_chunk_bytes = 4096;
  Feed feed(limits);
  MapDiff diff;
  for (uint32_t i = 0; i < 5000; ++i) diff.points.push_back(Point(i, static_cast<float>(i)));
  feed.ApplyMapDiff(diff);
  const int c = feed.AddClient("phone");
  ClientMap map;
  Drain(&feed, c, &map, limits.map_chunk_bytes);
  EXPECT_EQ(map.x.size(), 5000u);
  EXPECT_GE(map.frames, 5000 * 20 / 4096);
  EXPECT_TRUE(map.in_sync);
  EXPECT_EQ(map.x[4321], 4321.0f);
}

TEST(FeedTest, DiffsMergeWhileAClientIsBehind) {
  Feed feed;
  const int c = feed.AddClient("phone");
  ClientMap map;
  MapDiff first;
  first.points = {Point(1, 0), Point(2, 0), Point(3, 0)};
  feed.ApplyMapDiff(first);
  Drain(&feed, c, &map);
  ASSERT_EQ(map.x.size(), 3u);
  const int frames_before = map.frames;
  for (int i = 1; i <= 50; ++i) {
    MapDiff d;
    d.points = {Point(2, static_cast<float>(i))};
    feed.ApplyMapDiff(d);
  }
  MapDiff removal;
  removal.removed_points = {3};
  feed.ApplyMapDiff(removal);
  std::vector<uint8_t> buffer;
  Outgoing out;
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  ASSERT_EQ(out.kind, OutKind::kMapPoints);
  BinaryHeader h;
  std::string error;
  ASSERT_TRUE(ParseBinaryHeader(*out.chunk, &h, &error));
  EXPECT_EQ(h.count, 2u);  // 50 updates of point 2 merged into one record, plus one removal
  map.Apply(*out.chunk);
  EXPECT_EQ(map.frames, frames_before + 1);
  EXPECT_EQ(map.x.size(), 2u);
  EXPECT_EQ(map.x[2], 50.0f);
  EXPECT_EQ(map.x.count(3), 0u);
}

TEST(FeedTest, ReconnectingClientGetsAFreshSnapshotWithoutTombstones) {
  Feed feed;
  MapDiff d;
  for (uint32_t i = 0; i < 100; ++i) d.points.push_back(Point(i, 0));
  feed.ApplyMapDiff(d);
  MapDiff r;
  for (uint32_t i = 0; i < 50; ++i) r.removed_points.push_back(i);
  feed.ApplyMapDiff(r);
  const int first = feed.AddClient("phone");
  ClientMap map1;
  Drain(&feed, first, &map1);
  feed.RemoveClient(first);
  const int again = feed.AddClient("phone");
  std::vector<uint8_t> buffer;
  Outgoing out;
  ClientMap map2;
  map2.x[999] = 1;  // stale state from before the reconnect
  int records = 0;
  while (feed.Next(again, &out, &buffer)) {
    if (out.kind != OutKind::kMapPoints) continue;
    BinaryHeader h;
    std::string error;
    ASSERT_TRUE(ParseBinaryHeader(*out.chunk, &h, &error));
    if (records == 0) {
      EXPECT_TRUE(h.flags & kFlagReset);
    }
    records += h.count;
    map2.Apply(*out.chunk);
  }
  EXPECT_EQ(records, 50);  // the live points only
  EXPECT_EQ(map2.x, map1.x);
  EXPECT_EQ(map2.x.count(999), 0u);
}

TEST(FeedTest, AClientTooFarBehindIsResynced) {
  FeedLimits limits;
  limits.max_tombstones = 100;
  Feed feed(limits);
  const int lagging = feed.AddClient("lagging");
  ClientMap map;
  MapDiff d;
  for (uint32_t i = 0; i < 1000; ++i) d.points.push_back(Point(i, 0));
  feed.ApplyMapDiff(d);
  Drain(&feed, lagging, &map);
  ASSERT_EQ(map.x.size(), 1000u);
  // The client stops reading while most of the map is culled.
  for (uint32_t i = 0; i < 900; ++i) {
    MapDiff r;
    r.removed_points = {i};
    feed.ApplyMapDiff(r);
  }
  EXPECT_LE(feed.points(), 100u);
  const auto stats = feed.Stats();
  EXPECT_EQ(stats[0].resyncs, 2u);  // the first snapshot and one resync
  Drain(&feed, lagging, &map);
  EXPECT_EQ(map.x.size(), 100u);
  EXPECT_TRUE(map.in_sync);
}

TEST(FeedTest, RepliesAreBoundedPerClient) {
  FeedLimits limits;
  limits.max_replies = 4;
  Feed feed(limits);
  const int c = feed.AddClient("chatty");
  for (int i = 0; i < 10; ++i) feed.QueueReply(c, std::to_string(i));
  std::vector<uint8_t> buffer;
  Outgoing out;
  ASSERT_TRUE(feed.Next(c, &out, &buffer));
  EXPECT_EQ(*out.shared, "6");  // the 4 newest survive
  EXPECT_EQ(feed.Stats()[0].replies_dropped, 6u);
}

TEST(FeedTest, ClearMapResetsEveryClient) {
  Feed feed;
  const int c = feed.AddClient("phone");
  MapDiff d;
  d.points = {Point(1, 0)};
  feed.ApplyMapDiff(d);
  ClientMap map;
  Drain(&feed, c, &map);
  ASSERT_EQ(map.x.size(), 1u);
  feed.ClearMap();
  MapDiff e;
  e.points = {Point(7, 0)};
  feed.ApplyMapDiff(e);
  Drain(&feed, c, &map);
  EXPECT_EQ(map.x.size(), 1u);
  EXPECT_EQ(map.x.count(7), 1u);
}

}  // namespace
}  // namespace fathom::web
