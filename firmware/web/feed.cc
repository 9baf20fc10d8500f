// Feed: per-client priorities, coalescing, merged map diffs and chunked snapshots.
#include "firmware/web/feed.h"

#include <algorithm>
#include <cstring>

namespace fathom::web {

void Feed::SetStatus(std::string json_text) {
  SetStatus(std::make_shared<const std::string>(std::move(json_text)));
}

void Feed::SetStatus(std::shared_ptr<const std::string> json_text) {
  // Counted here, not when sending, so a client stuck in a write shows what it is missing.
  for (auto& [id, c] : clients_) {
    if (status_ != nullptr && c.status_seq < status_seq_) ++c.stats.status_coalesced;
  }
  status_ = std::move(json_text);
  ++status_seq_;
}

std::shared_ptr<const std::string> Feed::MakeThumbnailFrame(std::span<const uint8_t> jpeg,
                                                            double t_s) {
  auto frame = std::make_shared<std::string>(kBinaryHeaderBytes + jpeg.size(), '\0');
  uint64_t t_bits;
  std::memcpy(&t_bits, &t_s, sizeof t_bits);
  WriteBinaryHeader(BinaryKind::kThumbnail, 0, static_cast<uint32_t>(jpeg.size()), t_bits,
                    reinterpret_cast<uint8_t*>(frame->data()));
  if (!jpeg.empty()) std::memcpy(frame->data() + kBinaryHeaderBytes, jpeg.data(), jpeg.size());
  return frame;
}

void Feed::SetThumbnail(std::span<const uint8_t> jpeg, double t_s) {
  SetThumbnailFrame(MakeThumbnailFrame(jpeg, t_s));
}

void Feed::SetThumbnailFrame(std::shared_ptr<const std::string> frame) {
  for (auto& [id, c] : clients_) {
    if (thumbnail_ != nullptr && c.thumbnail_seq < thumbnail_seq_) ++c.stats.thumbnails_coalesced;
  }
  thumbnail_ = std::move(frame);
  ++thumbnail_seq_;
}

template <typename Record>
void Feed::PruneTombstones(VersionedStore<Record>* store, Lane Client::*lane) {
  if (store->tombstones() <= limits_.max_tombstones / 2) return;
  // Tombstones every client has passed are no longer needed (clients in a fresh snapshot
  // hold nothing yet and need none).
  uint64_t min_cursor = store->head();
  for (const auto& [id, c] : clients_) {
    const Lane& l = c.*lane;
    if (!l.reset) min_cursor = std::min(min_cursor, l.cursor);
  }
  store->PruneTombstones(min_cursor);
  if (store->tombstones() <= limits_.max_tombstones) return;
  // A client this far behind is cheaper to resync than to remember removals for.
  const std::size_t drop = store->tombstones() - limits_.max_tombstones / 2;
  store->PruneTombstones(store->NthTombstone(drop - 1));
  for (auto& [id, c] : clients_) {
    Lane& l = c.*lane;
    if (!l.reset && l.cursor < store->pruned_through()) {
      l = Lane{};
      ++c.stats.resyncs;
    }
  }
}

void Feed::ApplyMapDiff(const MapDiff& diff) {
  for (const auto& p : diff.points) points_.Upsert(p.id, p);
  for (uint32_t id : diff.removed_points) points_.Remove(id);
  for (const auto& k : diff.keyframes) keyframes_.Upsert(k.id, k.world_from_cam);
  for (uint32_t id : diff.removed_keyframes) keyframes_.Remove(id);
  if (!diff.removed_points.empty()) PruneTombstones(&points_, &Client::points);
  if (!diff.removed_keyframes.empty()) PruneTombstones(&keyframes_, &Client::keyframes);
}

void Feed::AddSavedPose(const SavedPose& pose) { saved_.Upsert(pose.id, pose); }

void Feed::ClearMap() {
  points_.Clear();
  keyframes_.Clear();
  for (auto& [id, c] : clients_) {
    c.points = Lane{};
    c.keyframes = Lane{};
    ++c.stats.resyncs;
  }
}

void Feed::ClearSavedPoses() {
  saved_.Clear();
  for (auto& [id, c] : clients_) c.saved = Lane{};
}

int Feed::AddClient(std::string peer) {
  const int id = next_client_++;
  Client& c = clients_[id];
  c.stats.id = id;
  c.stats.peer = std::move(peer);
  c.stats.resyncs = 1;
  // The current status and thumbnail go out at once; older ones were never this client's.
  c.status_seq = status_seq_ > 0 ? status_seq_ - 1 : 0;
  c.thumbnail_seq = thumbnail_seq_ > 0 ? thumbnail_seq_ - 1 : 0;
  return id;
}

void Feed::RemoveClient(int client) { clients_.erase(client); }

void Feed::SetControl(int client, bool control) {
  if (auto it = clients_.find(client); it != clients_.end()) it->second.stats.control = control;
}

bool Feed::QueueReply(int client, std::string json_text) {
  auto it = clients_.find(client);
  if (it == clients_.end()) return false;
  Client& c = it->second;
  bool kept_all = true;
  if (c.replies.size() >= limits_.max_replies) {
    c.replies.pop_front();
    ++c.stats.replies_dropped;
    kept_all = false;
  }
  c.replies.push_back(std::make_shared<const std::string>(std::move(json_text)));
  return kept_all;
}

template <typename Record, typename Append>
bool Feed::EncodeChunk(BinaryKind kind, const VersionedStore<Record>& store, Lane* lane,
                       std::size_t record_bytes, Append append, std::vector<uint8_t>* buffer) {
  if (!lane->reset && lane->cursor >= store.head()) return false;
  const std::size_t max_records =
      std::max<std::size_t>(1, (limits_.map_chunk_bytes - kBinaryHeaderBytes) / record_bytes);
  buffer->resize(kBinaryHeaderBytes);
  uint32_t count = 0;
  uint64_t last = lane->reset ? 0 : lane->cursor;
  const bool reset = lane->reset;
  store.VisitAfter(last, [&](uint32_t id, const Record* record, uint64_t seq) {
    if (count == max_records) return false;
    last = seq;
    if (record == nullptr && reset) return true;  // the client holds nothing yet
    append(id, record, buffer);
    ++count;
    return true;
  });
  uint16_t flags = 0;
  if (reset) flags |= kFlagReset;
  if (last >= store.head()) flags |= kFlagInSync;
  WriteBinaryHeader(kind, flags, count, static_cast<uint64_t>(store.live()), buffer->data());
  lane->cursor = last;
  lane->reset = false;
  return true;
}

bool Feed::Next(int client, Outgoing* out, std::vector<uint8_t>* chunk_buffer) {
  auto it = clients_.find(client);
  if (it == clients_.end()) return false;
  Client& c = it->second;
  *out = Outgoing{};
  if (!c.replies.empty()) {
    out->kind = OutKind::kReply;
    out->shared = std::move(c.replies.front());
    c.replies.pop_front();
    return true;
  }
  if (status_ != nullptr && c.status_seq < status_seq_) {
    c.status_seq = status_seq_;
    out->kind = OutKind::kStatus;
    out->shared = status_;
    return true;
  }
  out->binary = true;
  out->chunk = chunk_buffer;
  if (EncodeChunk(
          BinaryKind::kSavedPoses, saved_, &c.saved, kSavedPoseRecordBytes,
          [](uint32_t, const SavedPose* p, std::vector<uint8_t>* b) {
            AppendSavedPoseRecord(*p, b);
          },
          chunk_buffer)) {
    out->kind = OutKind::kSavedPoses;
    return true;
  }
  if (thumbnail_ != nullptr && c.thumbnail_seq < thumbnail_seq_) {
    c.thumbnail_seq = thumbnail_seq_;
    out->kind = OutKind::kThumbnail;
    out->chunk = nullptr;
    out->shared = thumbnail_;
    return true;
  }
  if (EncodeChunk(
          BinaryKind::kKeyframes, keyframes_, &c.keyframes, kKeyframeRecordBytes,
          [](uint32_t id, const Rigid3d* pose, std::vector<uint8_t>* b) {
            AppendKeyframeRecord(id, pose, b);
          },
          chunk_buffer)) {
    out->kind = OutKind::kKeyframes;
    return true;
  }
  if (EncodeChunk(
          BinaryKind::kMapPoints, points_, &c.points, kMapPointRecordBytes,
          [](uint32_t id, const MapPointUpdate* p, std::vector<uint8_t>* b) {
            if (p != nullptr) {
              AppendMapPointRecord(*p, b);
            } else {
              AppendRemovedMapPointRecord(id, b);
            }
          },
          chunk_buffer)) {
    out->kind = OutKind::kMapPoints;
    return true;
  }
  *out = Outgoing{};
  return false;
}

void Feed::Sent(int client, const Outgoing& out) {
  auto it = clients_.find(client);
  if (it == clients_.end()) return;
  ClientLinkStats& s = it->second.stats;
  s.bytes_sent += out.Bytes();
  ++s.messages_sent;
  switch (out.kind) {
    case OutKind::kStatus:
      ++s.status_sent;
      break;
    case OutKind::kThumbnail:
      ++s.thumbnails_sent;
      break;
    case OutKind::kSavedPoses:
    case OutKind::kKeyframes:
    case OutKind::kMapPoints:
      ++s.map_frames_sent;
      break;
    case OutKind::kReply:
      break;
  }
}

bool Feed::HasPending(int client) const {
  auto it = clients_.find(client);
  if (it == clients_.end()) return false;
  const Client& c = it->second;
  return !c.replies.empty() || (status_ != nullptr && c.status_seq < status_seq_) ||
         (thumbnail_ != nullptr && c.thumbnail_seq < thumbnail_seq_) || c.saved.reset ||
         c.saved.cursor < saved_.head() || c.keyframes.reset ||
         c.keyframes.cursor < keyframes_.head() || c.points.reset ||
         c.points.cursor < points_.head();
}

std::vector<ClientLinkStats> Feed::Stats() const {
  std::vector<ClientLinkStats> out;
  out.reserve(clients_.size());
  for (const auto& [id, c] : clients_) {
    out.push_back(c.stats);
    out.back().queued_replies = c.replies.size();
    out.back().in_sync = !c.points.reset && c.points.cursor >= points_.head() &&
                         !c.keyframes.reset && c.keyframes.cursor >= keyframes_.head();
  }
  return out;
}

ClientLinkStats* Feed::MutableStats(int client) {
  auto it = clients_.find(client);
  return it == clients_.end() ? nullptr : &it->second.stats;
}

}  // namespace fathom::web
