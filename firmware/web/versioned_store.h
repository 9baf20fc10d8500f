// VersionedStore: records by id stamped with the sequence number of their last change, so a
// viewer that has seen everything up to sequence c needs exactly the records after c.
#pragma once

#include <cstddef>
#include <cstdint>
#include <iterator>
#include <map>
#include <unordered_map>

namespace fathom::web {

// The web server's mirror of one kind of map element (points, keyframes, saved poses).
// Diffs merge by construction: a record changed ten times while a client was behind is sent
// once, with its latest value. Removals leave tombstones until every client has passed them.
// Not thread-safe; the owner serialises access.
template <typename Record>
class VersionedStore {
 public:
  // Inserts or replaces the record `id`; it becomes the newest change.
  void Upsert(uint32_t id, const Record& record) {
    auto [it, inserted] = entries_.try_emplace(id);
    Entry& e = it->second;
    if (!inserted) {
      by_seq_.erase(e.seq);
      if (e.removed) {
        tombstone_seqs_.erase(e.seq);
      }
    }
    e.record = record;
    e.removed = false;
    e.seq = ++head_;
    by_seq_.emplace(e.seq, id);
  }

  // Removes `id` (a no-op for an unknown id); clients that hold it receive a removal.
  void Remove(uint32_t id) {
    auto it = entries_.find(id);
    if (it == entries_.end() || it->second.removed) return;
    Entry& e = it->second;
    by_seq_.erase(e.seq);
    e.removed = true;
    e.seq = ++head_;
    by_seq_.emplace(e.seq, id);
    tombstone_seqs_.emplace(e.seq, id);
  }

  // Forgets everything (clients must then be reset); the sequence keeps counting.
  void Clear() {
    entries_.clear();
    by_seq_.clear();
    tombstone_seqs_.clear();
    pruned_through_ = head_;
  }

  // Calls fn(id, record_or_null_if_removed, seq) for changes with seq > cursor, oldest first,
  // until fn returns false.
  template <typename Fn>
  void VisitAfter(uint64_t cursor, Fn&& fn) const {
    for (auto it = by_seq_.upper_bound(cursor); it != by_seq_.end(); ++it) {
      const Entry& e = entries_.at(it->second);
      if (!fn(it->second, e.removed ? nullptr : &e.record, it->first)) return;
    }
  }

  // Drops tombstones with seq <= through; a client whose cursor is below pruned_through()
  // afterwards may have missed a removal and needs a reset.
  void PruneTombstones(uint64_t through) {
    while (!tombstone_seqs_.empty() && tombstone_seqs_.begin()->first <= through) {
      auto [seq, id] = *tombstone_seqs_.begin();
      by_seq_.erase(seq);
      entries_.erase(id);
      tombstone_seqs_.erase(tombstone_seqs_.begin());
      if (seq > pruned_through_) pruned_through_ = seq;
    }
  }
  // The seq of the oldest tombstone, or head() when there is none.
  uint64_t OldestTombstone() const {
    return tombstone_seqs_.empty() ? head_ : tombstone_seqs_.begin()->first;
  }
  // The seq of the `n`-th oldest tombstone (n < tombstones()).
  uint64_t NthTombstone(std::size_t n) const {
    auto it = tombstone_seqs_.begin();
    std::advance(it, static_cast<std::ptrdiff_t>(n));
    return it->first;
  }

  uint64_t head() const { return head_; }
  uint64_t pruned_through() const { return pruned_through_; }
  std::size_t live() const { return entries_.size() - tombstone_seqs_.size(); }
  std::size_t tombstones() const { return tombstone_seqs_.size(); }
  const Record* Find(uint32_t id) const {
    auto it = entries_.find(id);
    return it == entries_.end() || it->second.removed ? nullptr : &it->second.record;
  }

 private:
  struct Entry {
    Record record{};
    uint64_t seq = 0;
    bool removed = false;
  };
  std::unordered_map<uint32_t, Entry> entries_;
  std::map<uint64_t, uint32_t> by_seq_;          // every entry, live or tombstone
  std::map<uint64_t, uint32_t> tombstone_seqs_;  // tombstones only
  uint64_t head_ = 0;
  uint64_t pruned_through_ = 0;
};

}  // namespace fathom::web
