// Internal to the reducer: the expressions of its answers ((A ⊕ B) ⊗ C …) as a DAG of binary
// nodes, shared by every step and rendered once at the end.
#pragma once

#include <algorithm>
#include <limits>
#include <string>
#include <vector>

namespace atnet::graph::detail {

// ---- expressions: a DAG of binary nodes, rendered once at the end --------------------------

enum class NodeKind { kLeaf, kArm, kCompound, kMerge };

struct ExprRef {
  int node = -1;
  bool reversed = false;
  ExprRef flipped() const { return {node, !reversed}; }
};

struct ExprNode {
  NodeKind kind;
  std::string name;           // leaves and Delta-Y arms
  int at = -1;                // leaves: the network's AT id
  std::vector<ExprRef> args;  // compound/merge: 2; arms: the triangle's three sides
  int min_leaf;               // the smallest AT id below, to order merge operands like the paper
};

class Expressions {
 public:
  ExprRef leaf(const std::string& name, int at) {
    nodes_.push_back({NodeKind::kLeaf, name, at, {}, at});
    return {static_cast<int>(nodes_.size()) - 1, false};
  }
  ExprRef arm(const std::string& name, std::vector<ExprRef> sides) {
    int m = std::numeric_limits<int>::max();
    for (const auto& s : sides) m = std::min(m, nodes_[s.node].min_leaf);
    nodes_.push_back({NodeKind::kArm, name, -1, std::move(sides), m});
    return {static_cast<int>(nodes_.size()) - 1, false};
  }
  ExprRef binary(NodeKind k, ExprRef a, ExprRef b) {
    const int m = std::min(nodes_[a.node].min_leaf, nodes_[b.node].min_leaf);
    nodes_.push_back({k, "", -1, {a, b}, m});
    return {static_cast<int>(nodes_.size()) - 1, false};
  }
  int min_leaf(ExprRef r) const { return nodes_[r.node].min_leaf; }

  // Renders with reversal pushed to the leaves ((A ⊕ B)^R = B^R ⊕ A^R, (A ⊗ B)^R = A^R ⊗ B^R)
  // and associative runs flattened; iterative, so a chain of 10⁵ ATs cannot overflow the stack.
  // `max_len` > 0 stops after about that many bytes and ends the text with "…".
  std::string render(ExprRef root, bool ascii, std::size_t max_len = 0) const {
    const char* oplus = ascii ? " + " : " \u2295 ";
    const char* otimes = ascii ? " * " : " \u2297 ";
    struct Item {
      ExprRef ref;
      NodeKind parent;
      const char* text;  // non-null: emit this
    };
    std::string out;
    std::vector<Item> stack = {{root, NodeKind::kLeaf, nullptr}};
    while (!stack.empty()) {
      if (max_len && out.size() >= max_len) {
        out += "\u2026";
        break;
      }
      const Item it = stack.back();
      stack.pop_back();
      if (it.text) {
        out += it.text;
        continue;
      }
      const ExprNode& n = nodes_[it.ref.node];
      if (n.kind == NodeKind::kLeaf || n.kind == NodeKind::kArm) {
        out += n.name;
        if (it.ref.reversed) out += "^R";
        continue;
      }
      const bool paren = it.parent != NodeKind::kLeaf && it.parent != n.kind;
      ExprRef first = n.args[0], second = n.args[1];
      if (it.ref.reversed) {
        first = first.flipped(), second = second.flipped();
        if (n.kind == NodeKind::kCompound) std::swap(first, second);
      }
      if (paren) stack.push_back({{}, n.kind, ")"});
      stack.push_back({second, n.kind, nullptr});
      stack.push_back({{}, n.kind, n.kind == NodeKind::kCompound ? oplus : otimes});
      stack.push_back({first, n.kind, nullptr});
      if (paren) stack.push_back({{}, n.kind, "("});
    }
    return out;
  }

  // The network's AT ids below a node (each once).
  std::vector<int> leaves(ExprRef root) const {
    std::vector<int> out;
    std::vector<char> seen(nodes_.size(), 0);
    std::vector<int> stack = {root.node};
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      if (seen[i]) continue;
      seen[i] = 1;
      if (nodes_[i].kind == NodeKind::kLeaf) out.push_back(nodes_[i].at);
      for (const auto& a : nodes_[i].args) stack.push_back(a.node);
    }
    std::sort(out.begin(), out.end());
    return out;
  }

 private:
  std::vector<ExprNode> nodes_;
};

}  // namespace atnet::graph::detail
