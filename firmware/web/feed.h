// Feed: what the daemon has published and, per viewer, what it still needs, chosen by priority.
#pragma once

#include "firmware/web/protocol.h"
#include "firmware/web/versioned_store.h"

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace fathom::web {

struct FeedLimits {
  // Largest binary map frame (header included); large maps go out in chunks of this size.
  std::size_t map_chunk_bytes = 16 * 1024;
  // Tombstones kept for clients that lag behind; beyond this the laggards are resynced.
  std::size_t max_tombstones = 50000;
  // Command replies waiting for one client; more are dropped (oldest first) and counted.
  std::size_t max_replies = 16;
};

// What one client has been sent, in bytes and messages, and what it missed.
struct ClientLinkStats {
  int id = 0;
  std::string peer;
  bool control = false;
  uint64_t bytes_sent = 0;
  uint64_t messages_sent = 0;
  uint64_t status_sent = 0;
  uint64_t thumbnails_sent = 0;
  uint64_t map_frames_sent = 0;
  uint64_t status_coalesced = 0;  // statuses replaced by a newer one before they went out
  uint64_t thumbnails_coalesced = 0;
  uint64_t replies_dropped = 0;
  // Replies waiting for this client now (at most FeedLimits::max_replies).
  std::size_t queued_replies = 0;
  uint64_t resyncs = 0;          // full snapshots (connection, or fell too far behind)
  bool in_sync = false;          // holds the whole map as of its last frame
  double write_in_flight_s = 0;  // how long the current write has waited (0 = idle)
};

// The kinds of outgoing messages, highest priority first.
enum class OutKind { kReply, kStatus, kSavedPoses, kThumbnail, kKeyframes, kMapPoints };

// One message chosen for a client. Text and thumbnails are shared between clients (no copy);
// map chunks are encoded into the client's own reusable buffer.
struct Outgoing {
  OutKind kind = OutKind::kReply;
  bool binary = false;
  std::shared_ptr<const std::string> shared;  // status, thumbnail or reply
  const std::vector<uint8_t>* chunk = nullptr;
  std::size_t Bytes() const { return chunk != nullptr ? chunk->size() : shared->size(); }
};

// The latest status and thumbnail, the map mirror, and every client's cursor into them.
// Priorities: replies > status > saved poses > thumbnail > keyframes > map points. Status and
// thumbnail coalesce (latest wins); map diffs merge (VersionedStore). A client therefore holds
// O(1) pending state however far behind it is. Not thread-safe: WebServer holds its mutex.
class Feed {
 public:
  explicit Feed(FeedLimits limits = {}) : limits_(limits) {}

  // Publisher side.
  void SetStatus(std::string json_text);
  void SetStatus(std::shared_ptr<const std::string> json_text);
  void SetThumbnail(std::span<const uint8_t> jpeg, double t_s);
  // A ready thumbnail frame (MakeThumbnailFrame), built outside any lock.
  void SetThumbnailFrame(std::shared_ptr<const std::string> frame);
  static std::shared_ptr<const std::string> MakeThumbnailFrame(std::span<const uint8_t> jpeg,
                                                               double t_s);
  void ApplyMapDiff(const MapDiff& diff);
  void AddSavedPose(const SavedPose& pose);
  // Drops the whole map (e.g. a map was loaded); every client is sent a fresh snapshot.
  void ClearMap();
  // Drops the saved poses (a new survey started).
  void ClearSavedPoses();

  // Client side. A new client starts with a full snapshot.
  int AddClient(std::string peer);
  void RemoveClient(int client);
  void SetControl(int client, bool control);
  // Queues a reply (highest priority); returns false if the oldest had to be dropped.
  bool QueueReply(int client, std::string json_text);
  // Picks the next message for `client`; false when it has nothing new.
  bool Next(int client, Outgoing* out, std::vector<uint8_t>* chunk_buffer);
  // Accounts a finished write.
  void Sent(int client, const Outgoing& out);
  bool HasPending(int client) const;

  std::size_t clients() const { return clients_.size(); }
  std::vector<ClientLinkStats> Stats() const;
  ClientLinkStats* MutableStats(int client);
  std::size_t points() const { return points_.live(); }
  std::size_t keyframes() const { return keyframes_.live(); }
  std::size_t saved_poses() const { return saved_.live(); }
  uint64_t status_seq() const { return status_seq_; }

 private:
  struct Lane {
    uint64_t cursor = 0;
    bool reset = true;
  };
  struct Client {
    uint64_t status_seq = 0;
    uint64_t thumbnail_seq = 0;
    Lane points, keyframes, saved;
    std::deque<std::shared_ptr<const std::string>> replies;
    ClientLinkStats stats;
  };
  template <typename Record, typename Append>
  bool EncodeChunk(BinaryKind kind, const VersionedStore<Record>& store, Lane* lane,
                   std::size_t record_bytes, Append append, std::vector<uint8_t>* buffer);
  template <typename Record>
  void PruneTombstones(VersionedStore<Record>* store, Lane Client::*lane);

  FeedLimits limits_;
  std::shared_ptr<const std::string> status_;
  uint64_t status_seq_ = 0;
  std::shared_ptr<const std::string> thumbnail_;
  uint64_t thumbnail_seq_ = 0;
  VersionedStore<MapPointUpdate> points_;
  VersionedStore<Rigid3d> keyframes_;
  VersionedStore<SavedPose> saved_;
  std::map<int, Client> clients_;
  int next_client_ = 1;
};

}  // namespace fathom::web
