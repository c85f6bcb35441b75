//! Tic-tac-toe for `mimic demo`: the board, who has won, and the robot's
//! perfect play (full minimax over at most 9! positions, instant).

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Player {
    Robot,
    Opponent,
}

pub type Board = [Option<Player>; 9];

const LINES: [[usize; 3]; 8] = [[0, 1, 2], [3, 4, 5], [6, 7, 8], [0, 3, 6], [1, 4, 7], [2, 5, 8], [0, 4, 8], [2, 4, 6]];

pub fn winner(b: &Board) -> Option<Player> {
    LINES.iter().find_map(|l| match (b[l[0]], b[l[1]], b[l[2]]) {
        (Some(p), Some(q), Some(r)) if p == q && q == r => Some(p),
        _ => None,
    })
}

pub fn free(b: &Board) -> Vec<usize> {
    (0..9).filter(|&k| b[k].is_none()).collect()
}

pub fn over(b: &Board) -> bool {
    winner(b).is_some() || free(b).is_empty()
}

/// +1 the robot wins, -1 it loses, 0 a draw, with `to_move` to play; sooner wins score higher.
fn value(b: &mut Board, to_move: Player, depth: i32) -> i32 {
    match winner(b) {
        Some(Player::Robot) => return 10 - depth,
        Some(Player::Opponent) => return depth - 10,
        None if free(b).is_empty() => return 0,
        None => {}
    }
    let scores = free(b).into_iter().map(|k| {
        b[k] = Some(to_move);
        let next = if to_move == Player::Robot { Player::Opponent } else { Player::Robot };
        let v = value(b, next, depth + 1);
        b[k] = None;
        v
    });
    if to_move == Player::Robot {
        scores.max().unwrap_or(0)
    } else {
        scores.min().unwrap_or(0)
    }
}

/// Among equals, the centre, then the corners, then the edges, as a person plays.
const PREFERENCE: [usize; 9] = [4, 0, 2, 6, 8, 1, 3, 5, 7];

/// The robot's best cell, `None` when the game is over.
pub fn best_move(b: &Board) -> Option<usize> {
    if over(b) {
        return None;
    }
    let mut b = *b;
    let mut best: Option<(i32, usize)> = None;
    let options: Vec<usize> = PREFERENCE.into_iter().filter(|&k| b[k].is_none()).collect();
    for k in options {
        b[k] = Some(Player::Robot);
        let v = value(&mut b, Player::Opponent, 1);
        b[k] = None;
        if best.is_none_or(|(bv, _)| v > bv) {
            best = Some((v, k));
        }
    }
    best.map(|(_, k)| k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_robot_takes_a_win_blocks_a_loss_and_never_loses() {
        let (r, o) = (Some(Player::Robot), Some(Player::Opponent));
        // a win in one
        assert_eq!(best_move(&[r, r, None, o, o, None, None, None, None]), Some(2));
        // a loss to block
        assert_eq!(best_move(&[o, o, None, None, r, None, None, None, None]), Some(2));
        assert_eq!(winner(&[o, r, None, None, o, r, None, None, o]), Some(Player::Opponent));
        // against every opponent, the robot moving first never loses
        fn play(b: &mut Board) {
            if over(b) {
                assert_ne!(winner(b), Some(Player::Opponent), "{b:?}");
                return;
            }
            let k = best_move(b).expect("a move");
            b[k] = Some(Player::Robot);
            if over(b) {
                return play(b);
            }
            for m in free(b) {
                let mut c = *b;
                c[m] = Some(Player::Opponent);
                play(&mut c);
            }
            b[k] = None;
        }
        play(&mut [None; 9]);
        assert_eq!(best_move(&[None; 9]), Some(4), "the centre first");
    }
}
